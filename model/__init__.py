"""ipwec model package: equations of motion, simulator, signals, metrics and trial files."""
