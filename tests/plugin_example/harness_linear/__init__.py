"""The smallest learned method: PD targets as a linear map of the newest state."""
