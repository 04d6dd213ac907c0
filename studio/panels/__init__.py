"""One module per panel. Each panel builds its GUI in ``__init__`` and re-reads the state in
``refresh()``; callbacks change the state through ``studio.state`` and ask the app to redraw."""
