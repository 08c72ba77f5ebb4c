"""The browser cockpit: fly encounters by hand, record them as demonstrations, watch any agent.

``skydodge cockpit`` (``cli.py``) serves a page (``static/``) over a local web server
(``app.py``); each flight is the rollout flown in real time in a thread of its own
(``flight.py``), the page's messages are validated (``protocol.py``) and the flights are
recorded in the demonstrations' format (``store.py``).
"""
