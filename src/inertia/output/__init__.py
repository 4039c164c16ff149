"""What a run's outputs are drawn and written with: the drawable scenery (:mod:`.drawing`), the movie
(:mod:`.movie`), plots (:mod:`.plots`), preview.png (:mod:`.preview`), the browser viewer (:mod:`.viewer`) and
the exports (:mod:`.export`); every file is written atomically (:mod:`._atomic`). Nothing here changes
matplotlib's backend: figures are drawn on their own Agg canvas."""
