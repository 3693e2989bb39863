# Tests for wire (owned by its implementer).
