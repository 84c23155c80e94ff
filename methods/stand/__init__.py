"""Stand still: the floor row of the comparison. No training, no model: the policy holds the
neutral pose's PD targets whatever the caption."""
