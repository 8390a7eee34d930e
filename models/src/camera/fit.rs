//! Fitting a polynomial to any other model. SKELETON.
