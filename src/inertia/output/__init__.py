"""What a run's outputs are drawn and written with: the drawable scenery (``.drawing``), the movie
(``.movie``), plots (``.plots``), preview.png (``.preview``), the browser viewer (``.viewer``) and
the exports (``.export``); every file is written atomically (``._atomic``). Nothing here changes
matplotlib's backend: figures are drawn on their own Agg canvas."""
