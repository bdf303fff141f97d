//! The interface between response models (learned or physical) and the planner.

/// Anything that predicts the normalized response `[vx, vy, omega]` of a poke
/// (object frame at push start; see the crate docs for the conventions).
pub trait ResponseModel {
    /// The predicted response to the poke `(phi, alpha)`.
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3];
}

impl<T: ResponseModel + ?Sized> ResponseModel for &T {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        (**self).predict(phi, alpha)
    }
}
