//! Error metrics between an image and its reference.
