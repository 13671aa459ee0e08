# How `parrot` is built: dynfm.models.get("parrot", **options). No training.
model: parrot
kind: reference
options:
  motif: 4            # length of the latest segment matched against the rest of the context
  use_actions: false  # true: the actions join the match
  exclude: null       # skip candidates ending within this many steps of the query (null: = motif)
