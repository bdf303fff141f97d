//! `poke goal`: send a pusher goal to a running controller and wait for its outcome.

use anyhow::{anyhow, bail, Context};
use poke_contract::messages::{GoalKind, PusherGoal};
use poke_contract::{services, Domain, MAX_WAYPOINTS};
use poke_runtime::client::{ClientError, ControllerClient};
use std::time::Duration;

/// `poke goal`: one pusher goal over the controller's request-response service.
#[derive(Debug, Clone, clap::Args)]
pub struct GoalArgs {
    /// Polyline point `X,Y,Z` in world, m (repeat for more, up to 32).
    #[arg(long = "point", value_name = "X,Y,Z", value_parser = parse_point)]
    pub points: Vec<[f64; 3]>,
    /// Hold the current pusher position instead of a polyline.
    #[arg(long, conflicts_with_all = ["points", "stop"])]
    pub hold: bool,
    /// Stop (zero joint velocities) instead of a polyline.
    #[arg(long, conflicts_with = "points")]
    pub stop: bool,
    /// Tip speed along the polyline, m/s.
    #[arg(long, default_value_t = 0.05)]
    pub speed: f64,
    /// Tool index of the robot description.
    #[arg(long, default_value_t = 0)]
    pub tool: u32,
    /// Cylinder axis `X,Y,Z` (unit, from the tip up the cylinder).
    #[arg(long, value_name = "X,Y,Z", default_value = "0,0,1", value_parser = parse_point)]
    pub axis: [f64; 3],
    /// Wall-clock seconds to wait for the goal to finish.
    #[arg(long, default_value_t = 120.0)]
    pub timeout: f64,
    /// iceoryx2 domain of the set.
    #[arg(long, default_value = "default", value_parser = crate::parse_domain)]
    pub domain: Domain,
}

/// Parses `X,Y,Z` (three finite numbers).
pub fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("{s:?}: expected three finite numbers X,Y,Z")),
    }
}

/// The goal the arguments describe (with id 0: the client sets it).
pub fn goal_of(args: &GoalArgs) -> anyhow::Result<PusherGoal> {
    let kind = if args.hold {
        GoalKind::Hold
    } else if args.stop {
        GoalKind::Stop
    } else if args.points.is_empty() {
        bail!("give --point X,Y,Z (one or more), --hold or --stop");
    } else {
        GoalKind::Polyline
    };
    if args.points.len() > MAX_WAYPOINTS {
        bail!("{} points: at most {MAX_WAYPOINTS} allowed", args.points.len());
    }
    let mut goal = PusherGoal {
        kind: kind.code(),
        tool: args.tool,
        n_points: args.points.len() as u32,
        speed: args.speed,
        axis: args.axis,
        ..PusherGoal::default()
    };
    goal.points[..args.points.len()].copy_from_slice(&args.points);
    Ok(goal)
}

/// Sends the goal, waits for done or aborted, prints the outcome. A
/// rejected or aborted goal is an error.
pub fn run(args: GoalArgs) -> anyhow::Result<()> {
    let mut goal = goal_of(&args)?;
    let node = services::create_node(&args.domain, "tools.goal").context("cannot create the goal node")?;
    let mut client = ControllerClient::new(&node).context("cannot open the controller's goal service")?;
    goal.goal_id = client.new_goal_id();
    let reply = client.send_goal(&goal, Duration::from_secs(5)).map_err(|e| match e {
        ClientError::Timeout { .. } => anyhow!("{e} (is rt_control running in domain {}?)", args.domain),
        e => anyhow!(e),
    })?;
    println!("goal {} accepted", reply.goal_id);
    let timeout = Duration::from_secs_f64(args.timeout.max(0.0));
    let done = client.wait_goal(goal.goal_id, timeout, |_| {})?;
    println!(
        "goal {} done at robot time {:.3} s: pusher {:?} m, position error {:.3} mm",
        done.goal_id,
        done.stamp.t_ns as f64 * 1e-9,
        done.pusher_nominal,
        done.position_error * 1e3
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        goal: GoalArgs,
    }

    #[test]
    fn points_parse_into_a_polyline_goal() {
        let cli = Cli::try_parse_from(["goal", "--point", "0.1,0.2,0.01", "--point", "0.1,0.25,0.01", "--speed", "0.03"]).unwrap();
        let g = goal_of(&cli.goal).unwrap();
        assert_eq!(g.kind, GoalKind::Polyline.code());
        assert_eq!(g.n_points, 2);
        assert_eq!(g.points[1], [0.1, 0.25, 0.01]);
        assert_eq!(g.speed, 0.03);
        assert!(Cli::try_parse_from(["goal", "--point", "0.1,nan,0"]).is_err());
        assert!(Cli::try_parse_from(["goal", "--point", "0.1,0.2"]).is_err());
        let none = Cli::try_parse_from(["goal"]).unwrap();
        assert!(goal_of(&none.goal).is_err());
        let hold = Cli::try_parse_from(["goal", "--hold"]).unwrap();
        assert_eq!(goal_of(&hold.goal).unwrap().kind, GoalKind::Hold.code());
    }
}
