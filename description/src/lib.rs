//! Data formats of poke: the robot descriptions in `robots/*.toml` and the
//! object descriptions in `objects/*.toml`. Every process that needs a robot
//! or an object reads it through this crate, so a file means the same to the
//! simulator, the controller, perception and the learner. Every such file
//! fails with the one [`ConfigError`], which names the file, the field, the
//! value and the allowed range.

pub mod config_error;
pub mod object;
pub mod robot;
pub mod table;
pub mod tip_map;

pub use config_error::*;
pub use object::*;
pub use robot::*;
pub use table::*;
pub use tip_map::*;
