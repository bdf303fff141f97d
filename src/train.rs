//! `poke train` (being written).
use crate::run::CommandError;
pub fn main(_argv: Vec<String>) -> Result<(), CommandError> {
    Err(CommandError::Failed("poke train is not implemented yet".into()))
}
