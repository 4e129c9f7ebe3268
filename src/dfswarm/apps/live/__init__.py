"""The live browser interface (``dfswarm serve``): a person shapes a running mission.

Its web packages are the optional extra ``dfswarm[live]``; nothing here imports them until a
server is made (:func:`dfswarm.apps.live.server.require` names the extra when they are missing).
"""
