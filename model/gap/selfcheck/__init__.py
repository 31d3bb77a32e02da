"""The blinded self-checks of the gap diagnosis on hidden cases from the bench emulator."""
