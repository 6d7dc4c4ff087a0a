//! pst-pusht-sim
