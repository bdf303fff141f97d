//! perception library.
