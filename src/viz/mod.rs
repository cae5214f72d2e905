//! Glue between the sim and the renderer: scene building and the `snapshot` command (issue 3).
