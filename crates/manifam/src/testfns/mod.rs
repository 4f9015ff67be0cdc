//! Test tasks with known answers.
