//! wgpu renderer (issue 3).
