"""Pure control: observations and time in, commands and new state out. No clock, no IO."""
