//! The pipeline of Algorithm 1 with BuildModelOnPCA (Algorithm 2).
