//! The Python example bridge (`bridges/python/bridge.py`) for system tests:
//! its virtual environment, created on first use under the cargo target
//! directory, and its command line.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `bridges/python/` of the checkout.
pub fn bridge_dir() -> PathBuf {
    super::data_dir().join("bridges/python")
}

/// The cargo target directory the tests were built into (`CARGO_TARGET_DIR`
/// or `<workspace>/target`): the parent of the binaries' profile directory.
pub fn target_dir() -> PathBuf {
    super::bin_dir().parent().expect("the binaries' directory has a parent").to_path_buf()
}

/// The Python interpreter of the bridge's venv, `<target>/pyvenv/bin/python`.
///
/// If the venv is missing, or was made from another `requirements.txt`, it
/// is created: `python3 -m venv` in a scratch directory, `pip install -r
/// bridges/python/requirements.txt` (iceoryx2 0.10.0 from PyPI), then renamed
/// into place, so a venv that exists is complete. A lock file serializes
/// test binaries that need it at once. Panics with what is missing (python3
/// ≥ 3.11 with venv and pip, or the network to PyPI).
pub fn bridge_python() -> PathBuf {
    let target = target_dir();
    let venv = target.join("pyvenv");
    let python = venv.join("bin/python");
    let requirements = bridge_dir().join("requirements.txt");
    let wanted = std::fs::read_to_string(&requirements).unwrap_or_else(|e| panic!("{}: {e}", requirements.display()));
    let marker = venv.join("requirements.txt");
    let current = || python.is_file() && std::fs::read_to_string(&marker).is_ok_and(|t| t == wanted);
    if current() {
        return python;
    }
    std::fs::create_dir_all(&target).unwrap();
    let _lock = FileLock::acquire(&target.join("pyvenv.lock"));
    if current() {
        return python;
    }
    let scratch = target.join(format!("pyvenv.tmp{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let version = run(Command::new("python3").args(["-c", "import sys; print(sys.version.split()[0]); sys.exit(sys.version_info < (3, 11))"]));
    match version {
        Err(e) => panic!("python3 not found ({e}): the Python bridge tests need python3 >= 3.11 (tomllib) with venv and pip on PATH"),
        Ok((false, out)) => panic!("python3 {out}: the Python bridge needs >= 3.11 (tomllib)"),
        Ok((true, _)) => {}
    }
    match run(Command::new("python3").arg("-m").arg("venv").arg(&scratch)) {
        Ok((true, _)) => {}
        Ok((false, out)) | Err(out) => panic!(
            "python3 -m venv {} failed (on Debian/Ubuntu: apt install python3-venv):\n{out}",
            scratch.display()
        ),
    }
    let scratch_python = scratch.join("bin/python");
    let pip = Command::new(&scratch_python)
        .args(["-m", "pip", "install", "--disable-pip-version-check", "--quiet", "-r"])
        .arg(&requirements)
        .env("PIP_NO_INPUT", "1")
        .output();
    match pip {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "{} -m pip install -r {} failed (pip missing from the venv, no network to PyPI, or no wheel for this platform):\n{}{}",
            scratch_python.display(),
            requirements.display(),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!("cannot run {}: {e}", scratch_python.display()),
    }
    std::fs::write(scratch.join("requirements.txt"), &wanted).unwrap();
    let _ = std::fs::remove_dir_all(&venv);
    std::fs::rename(&scratch, &venv).unwrap_or_else(|e| panic!("rename {} to {}: {e}", scratch.display(), venv.display()));
    assert!(current(), "{} is not usable after its creation", python.display());
    python
}

/// Runs `cmd`; (success, stdout + stderr), or the error of starting it.
fn run(cmd: &mut Command) -> Result<(bool, String), String> {
    let o = cmd.stdin(Stdio::null()).output().map_err(|e| e.to_string())?;
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    Ok((o.status.success(), text.trim().to_string()))
}

/// An exclusive `flock` on a file, released on drop.
struct FileLock(std::fs::File);

impl FileLock {
    fn acquire(path: &Path) -> FileLock {
        use std::os::fd::AsRawFd;
        let f = std::fs::File::create(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        // SAFETY: flock on a file descriptor this process owns.
        let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX) };
        assert_eq!(rc, 0, "flock {}: {}", path.display(), std::io::Error::last_os_error());
        FileLock(f)
    }
}

impl Drop for FileLock {
    fn drop(&mut self) {
        use std::os::fd::AsRawFd;
        // SAFETY: as in acquire.
        unsafe { libc::flock(self.0.as_raw_fd(), libc::LOCK_UN) };
    }
}

/// The bridge's command line for `domain` and `robot` (a name under
/// `robots/` or a path), with `extra` arguments: `<venv>/bin/python
/// bridges/python/bridge.py --domain D --robot R ...`.
pub fn bridge_command(domain: &poke_contract::Domain, robot: &str, extra: &[&str]) -> Command {
    let mut cmd = Command::new(bridge_python());
    cmd.arg(bridge_dir().join("bridge.py")).args(["--domain", domain.name(), "--robot", robot]).args(extra);
    cmd
}

/// SCHED_FIFO priority the tests give the bridge's loop (below rt_control's
/// default 40): a 1 kHz CPython loop at normal priority on a loaded machine
/// misses deadlines by more than the contract's rules allow. Without the
/// permission the bridge warns and runs normally.
pub const BRIDGE_PRIORITY: &str = "30";

/// The bridge as a hardware for the conformance suite
/// (`common::hardware_conformance`): `<venv>/bin/python
/// bridges/python/bridge.py --rt-priority` [`BRIDGE_PRIORITY`], robot
/// `pa10` (the suite appends `--domain` and `--robot`).
pub fn hardware_command() -> super::hardware_conformance::HardwareCommand {
    let argv = [bridge_python(), bridge_dir().join("bridge.py")].map(|p| p.to_string_lossy().into_owned());
    let mut argv = argv.to_vec();
    argv.extend(["--rt-priority".to_string(), BRIDGE_PRIORITY.to_string()]);
    super::hardware_conformance::HardwareCommand { name: "bridge.py".into(), argv, robot: "pa10".into() }
}

/// Starts the bridge as a [`super::Proc`] (log in the domain's log directory).
pub fn start_bridge(domain: &poke_contract::Domain, robot: &str, extra: &[&str]) -> super::Proc {
    let log = super::log_dir(domain).join("bridge.py.log");
    let out = std::fs::File::create(&log).unwrap();
    let child = bridge_command(domain, robot, extra)
        .stdin(Stdio::null())
        .stdout(out.try_clone().unwrap())
        .stderr(out)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start bridges/python/bridge.py: {e}"));
    super::Proc { name: "bridge.py".into(), child, log }
}
