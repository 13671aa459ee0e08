"""The leaderboard: validation of results folders, tables, the claims table, plots and the static page."""
