//! pst-transforms
