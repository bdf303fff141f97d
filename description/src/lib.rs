//! Data formats of poke: the robot descriptions in `robots/*.toml` and the
//! object descriptions in `objects/*.toml`. Every process that needs a robot
//! or an object reads it through this crate, so a file means the same to the
//! simulator, the controller, perception and the learner.

pub mod object;
pub mod robot;
pub mod table;
pub mod tip_map;

pub use object::*;
pub use robot::*;
pub use table::*;
pub use tip_map::*;
