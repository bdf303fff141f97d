//! Starting, supervising and stopping the processes of the set.
//!
//! The supervisor reaps its children (a killed child that is never reaped
//! still looks alive to iceoryx2), notices at once when one exits and says
//! which one and why, and on shutdown stops them all and checks that no
//! shared-memory resources of the domain are left behind.


use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One supervised process.
pub struct Supervised {
    /// Its name (the binary's name).
    pub name: &'static str,
    child: Child,
    exited: Option<String>,
}

/// Why a process of the set could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// The binary is not next to the launcher.
    #[error("the {name} binary is not at {} (build the whole workspace: cargo build --release)", path.display())]
    Missing { name: &'static str, path: PathBuf },
    /// The operating system refused to start it.
    #[error("cannot start {name}: {error}")]
    Os { name: &'static str, error: std::io::Error },
}

/// The directory of the process binaries: the launcher's own directory.
pub fn bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Whether process `pid` is stopped by a signal (SIGSTOP, SIGTSTP; state
/// `T` in `/proc/PID/stat`).
pub fn is_stopped(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return false };
    // "PID (COMM) STATE ...": COMM may hold spaces and parentheses.
    stat.rfind(')').and_then(|i| stat[i + 1..].trim_start().chars().next()) == Some('T')
}

/// The set of supervised processes.
#[derive(Default)]
pub struct ProcessSet {
    pub procs: Vec<Supervised>,
}

/// Describes an exit status: "exited with status 3" / "killed by signal 9 (SIGKILL)".
pub fn describe_status(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        format!("exited with status {code}")
    } else if let Some(sig) = status.signal() {
        let name = match sig {
            libc::SIGKILL => " (SIGKILL)",
            libc::SIGTERM => " (SIGTERM)",
            libc::SIGINT => " (SIGINT)",
            libc::SIGSEGV => " (SIGSEGV)",
            libc::SIGABRT => " (SIGABRT)",
            _ => "",
        };
        format!("killed by signal {sig}{name}")
    } else {
        format!("ended ({status})")
    }
}

/// Where children's stderr goes: `None` (default) the launcher's stderr,
/// else `DIR/<name>.log` (appended).
static CHILD_LOG_DIR: std::sync::Mutex<Option<std::path::PathBuf>> = std::sync::Mutex::new(None);

/// Sends the stderr of every child started from now on to `dir/<name>.log`
/// (`None`: to the launcher's stderr). `poke demo` uses it to keep its
/// output to one status line per step.
pub fn set_child_log_dir(dir: Option<std::path::PathBuf>) {
    if let Ok(mut d) = CHILD_LOG_DIR.lock() {
        *d = dir;
    }
}

/// The log file of child `name` in the log directory, if one is set.
fn child_log(name: &str) -> Option<std::fs::File> {
    let d = CHILD_LOG_DIR.lock().ok().and_then(|d| d.clone())?;
    let _ = std::fs::create_dir_all(&d);
    std::fs::OpenOptions::new().create(true).append(true).open(d.join(format!("{name}.log"))).ok()
}

fn child_stderr(name: &str) -> Stdio {
    child_log(name).map_or_else(Stdio::inherit, Stdio::from)
}

/// Copies a child's stderr, line by line, to where [`child_stderr`] would
/// have sent it, from a thread that ends with the child's stderr; the
/// receiver gets one message when a line starting with `ready` went by.
pub fn forward_stderr(name: &str, stderr: std::process::ChildStderr, ready: &'static str) -> std::sync::mpsc::Receiver<()> {
    use std::io::{BufRead, Write};
    let (tx, rx) = std::sync::mpsc::channel();
    let mut log = child_log(name);
    std::thread::spawn(move || {
        let mut signalled = false;
        for line in std::io::BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            match log.as_mut() {
                Some(f) => drop(writeln!(f, "{line}")),
                None => eprintln!("{line}"),
            }
            if !signalled && line.starts_with(ready) {
                signalled = true;
                let _ = tx.send(());
            }
        }
    });
    rx
}

impl ProcessSet {
    /// Starts `name` from the binary directory with `args`. Its stderr goes
    /// to the launcher's stderr (or the log directory, see
    /// [`set_child_log_dir`]); its stdout is discarded (processes log to stderr).
    pub fn spawn(&mut self, name: &'static str, args: &[String]) -> Result<u32, SpawnError> {
        self.start(name, args, child_stderr(name))
    }

    /// Starts `name` like [`ProcessSet::spawn`], its stderr piped to the
    /// launcher (see [`forward_stderr`]).
    pub fn spawn_piped(&mut self, name: &'static str, args: &[String]) -> Result<std::process::ChildStderr, SpawnError> {
        self.start(name, args, Stdio::piped())?;
        let p = self.procs.last_mut().expect("just started");
        Ok(p.child.stderr.take().expect("stderr piped"))
    }

    /// Starts `program` (a path, or a name looked up in `PATH`) with `args`
    /// under the name `name`, like [`ProcessSet::spawn`]: a command the
    /// user gave (`poke run --hardware CMD`).
    pub fn spawn_command(&mut self, name: &'static str, program: &str, args: &[String]) -> Result<u32, SpawnError> {
        self.start_path(name, Path::new(program), args, child_stderr(name))
    }

    fn start(&mut self, name: &'static str, args: &[String], stderr: Stdio) -> Result<u32, SpawnError> {
        let path = bin_dir().join(name);
        if !path.is_file() {
            return Err(SpawnError::Missing { name, path });
        }
        self.start_path(name, &path, args, stderr)
    }

    fn start_path(&mut self, name: &'static str, path: &Path, args: &[String], stderr: Stdio) -> Result<u32, SpawnError> {
        let mut command = Command::new(path);
        command.args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(stderr);
        // A child outlives a launcher that dies without stopping it (killed,
        // or by SIGPIPE when its own output's reader went away) as an
        // orphan: a lockstep simulator then waits for ever. The kernel sends
        // it SIGTERM, its orderly stop, when the launching thread dies (the
        // thread, not the process: sets are started from threads that
        // outlive them).
        let launcher = std::process::id() as libc::pid_t;
        // SAFETY: prctl, getppid and raise are async-signal-safe; nothing
        // else runs between fork and exec.
        unsafe {
            use std::os::unix::process::CommandExt;
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher died before the prctl took effect. (Not a
                // raise(SIGTERM): until exec the child has the launcher's
                // handler, which only sets a flag.)
                if libc::getppid() != launcher {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let child = command.spawn().map_err(|error| SpawnError::Os { name, error })?;
        let pid = child.id();
        self.procs.push(Supervised { name, child, exited: None });
        Ok(pid)
    }

    /// Reaps exited children; returns the first newly exited one as
    /// (name, description).
    pub fn poll_exits(&mut self) -> Option<(&'static str, String)> {
        let mut first = None;
        for p in &mut self.procs {
            if p.exited.is_some() {
                continue;
            }
            if let Ok(Some(status)) = p.child.try_wait() {
                let d = describe_status(status);
                p.exited = Some(d.clone());
                if first.is_none() {
                    first = Some((p.name, d));
                }
            }
        }
        first
    }

    /// Pid of a running process by name.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.procs.iter().find(|p| p.name == name && p.exited.is_none()).map(|p| p.child.id())
    }

    /// Stops every running child: SIGTERM, then SIGKILL after `grace`; reaps all.
    /// Returns how each one ended.
    pub fn stop_all(&mut self, grace: Duration) -> Vec<(&'static str, String)> {
        self.stop_where(|_| true, grace);
        self.procs.iter().map(|p| (p.name, p.exited.clone().unwrap_or_default())).collect()
    }

    /// Stops the running children named `name` like [`ProcessSet::stop_all`].
    pub fn stop(&mut self, name: &str, grace: Duration) {
        self.stop_where(|n| n == name, grace)
    }

    fn stop_where(&mut self, which: impl Fn(&str) -> bool, grace: Duration) {
        for p in &mut self.procs {
            if p.exited.is_none() && which(p.name) {
                // SAFETY: kill on our own child's pid. A stopped (frozen)
                // child takes the SIGTERM only once it is continued.
                unsafe {
                    libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM);
                    libc::kill(p.child.id() as libc::pid_t, libc::SIGCONT);
                }
            }
        }
        let deadline = Instant::now() + grace;
        loop {
            self.poll_exits();
            if self.procs.iter().all(|p| p.exited.is_some() || !which(p.name)) || Instant::now() > deadline {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        for p in &mut self.procs {
            if p.exited.is_none() && which(p.name) {
                let _ = p.child.kill();
                if let Ok(status) = p.child.wait() {
                    p.exited = Some(format!("{} after SIGTERM was ignored", describe_status(status)));
                }
            }
        }
    }
}

pub use poke_contract::leftovers;
