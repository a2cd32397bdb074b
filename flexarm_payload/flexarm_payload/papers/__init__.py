"""The seed papers' studies (``make reproduce``): one module per paper, nothing else imports them.

``yao1993`` (DLCC of the Appendix 2 arm), ``mlcc2010`` (MLCC Tables 1-2, observer, the ROS
graph), ``robotica2009`` (indirect optimal control, Tables II-V, elbow branches, minimum
vibration, the planned trajectory in the closed loop); ``common``, ``plots`` shared helpers;
``python -m flexarm_payload.papers`` runs them all and writes ``docs/reproduction*.md``.
"""
