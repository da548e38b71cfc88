"""Pure perception: images in, frozen observations out. No clock, no IO."""
