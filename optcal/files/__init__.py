"""Files and units at the edges: the setup (TOML), pose lists and measurement files (CSV), conventions, atomic output."""
