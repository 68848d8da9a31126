//! The quick study end to end on the committed gazebo scene.
