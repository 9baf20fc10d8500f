# The daemon's web server (Boost.Beast HTTP + WebSocket), the viewer protocol, and a stand-in
# publisher for tests and demos.
