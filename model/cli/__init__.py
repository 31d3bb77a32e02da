"""The ``ipwec`` command: one module per command family; ``main`` builds the parser."""
