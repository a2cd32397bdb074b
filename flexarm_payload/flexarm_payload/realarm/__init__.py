"""The real arm (issue 11): recordings, the rig's signal chain, validation and identification."""
