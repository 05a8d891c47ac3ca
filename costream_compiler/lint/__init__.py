"""``costream lint``: schema and semantic checks of task specs (rules ``CS000``-``CS110``)."""
