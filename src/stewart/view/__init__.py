"""The operator's view: replay and live 3D view (viser), MCAP logs (docs/operator-view.md,
docs/logs.md).

``runlog`` reads a run folder back; ``mcap_export`` writes it as MCAP with ROS 2
messages; ``scene`` draws the platform; ``app`` is the viser server (replay and
live); ``live`` is the loop observer and the browser's control (e-stop, token,
heartbeat).  viser is imported only by ``scene``/``app`` when a view opens.
"""
