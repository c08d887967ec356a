"""The faces: command line, text reports, figures (matplotlib), the paper's reproduction.
May import every layer below; nothing imports it."""
