"""Study SPEC files shipped as package data (TOML)."""
