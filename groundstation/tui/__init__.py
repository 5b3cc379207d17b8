"""The Textual TUI: the flight screen (gs demo, gs fly) and its widgets."""
