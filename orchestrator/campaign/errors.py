"""The error of a campaign spec, or of a campaign folder: one line that names the entry."""


class CampaignError(ValueError):
    """A campaign spec (or one of its design points) is invalid; the message names the entry."""
