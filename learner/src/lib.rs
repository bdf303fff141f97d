//! learner library.
