//! One poke setup per tool of the robot.

use poke_planning::{PokeGeometryConfig, PokeSetup};
use poke_description::{ObjectDescription, RobotDescription};

/// Why a tool's poke setup could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The tool's geometry is refused.
    #[error("tool {tool}: {reason}")]
    Tool {
        /// The tool's name.
        tool: String,
        /// Why.
        reason: String,
    },
    /// The map of another tool's tip could not be computed.
    #[error("tool {tool} with tool {other}: {reason}")]
    Companion {
        /// The tool's name.
        tool: String,
        /// The other tool's name.
        other: String,
        /// Why.
        reason: String,
    },
}

/// One [`PokeSetup`] per tool of the robot. On a hand with several tools,
/// each setup carries the maps of the other tools' tips that hang low enough
/// to touch the object (tabulated at the pushing height; a tip below the
/// object's top when this tool is at the approach height), so routes keep
/// them clear of it too.
pub fn tool_setups(desc: &RobotDescription, object: &ObjectDescription) -> Result<Vec<PokeSetup>, SetupError> {
    /// Grid points per axis of a companion tip map (~1.2 cm apart on the Hoap-3).
    const MAP_POINTS: usize = 9;
    (0..desc.tools.len())
        .map(|i| {
            let t = &desc.tools[i];
            let setup = PokeSetup::new(
                object.vertices(),
                object.height(),
                t.radius,
                t.reach_min,
                t.reach_max,
                desc.control.pushing_height,
                PokeGeometryConfig::default(),
            )
            .map_err(|e| SetupError::Tool { tool: t.name.clone(), reason: e.to_string() })?;
            let mut companions = Vec::new();
            for other in (0..desc.tools.len()).filter(|&o| o != i) {
                let map = poke_kinematics::companion_tip_map(desc, i, other, [MAP_POINTS; 2]).map_err(|e| SetupError::Companion {
                    tool: t.name.clone(),
                    other: desc.tools[other].name.clone(),
                    reason: e.to_string(),
                })?;
                let lowest = map.offsets.iter().map(|o| o[2]).fold(f64::INFINITY, f64::min);
                if setup.approach_height + lowest < object.height() + setup.config.path_clearance {
                    companions.push(map);
                }
            }
            Ok(setup.with_companions(companions))
        })
        .collect()
}
