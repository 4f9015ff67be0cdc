//! The result: a manipulation family, a GMM in a PCA-reduced space, saved as `manifam.family.v1`.
