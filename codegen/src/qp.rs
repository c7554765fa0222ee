//! The task function approach QP (being written).
