//! The GPU texture packing of this structure (thesis section 4.x.3) comes with the GPU unit.
