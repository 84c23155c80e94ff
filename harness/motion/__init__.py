"""Text-annotated motions: clip type, procedural library, HumanML3D + AMASS loader."""
