"""Results of suite cells, and the leaderboards rendered from them."""
