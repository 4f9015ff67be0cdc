//! Plots with plotters and the shipped font.
