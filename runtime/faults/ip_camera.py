"""A network camera for the camera faults: MJPEG over HTTP, as IP cameras serve it, on localhost.

navrun reads it through OpenCV's FFmpeg backend like any camera URL, so a scenario can make the
device vanish for real: kill this process and the live capture fails, start it again and navrun's
reopen with backoff finds it. Frames are the synthetic source's, at the profile's size and rate.

    python -m runtime.faults.ip_camera --port N --width W --height H --fps F
"""

import argparse
import http.server
import socketserver

import cv2

from firmware_bridge.ratekeeper import Overrun, Ratekeeper
from profiles.camera_format import FORMATS
from runtime.capture.synthetic import SyntheticCamera

BOUNDARY = b"frame"


def serve(port: int, width: int, height: int, fps: float) -> None:
    camera = SyntheticCamera(FORMATS["bgr8"], width, height, fps)
    camera.open()

    class Stream(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY.decode()}")
            self.end_headers()
            pace = Ratekeeper(round(1e9 / fps), overrun=Overrun.REBASE)
            try:
                while True:
                    pace.wait()
                    frame = camera.read_latest()
                    if frame is not None:
                        jpeg = cv2.imencode(".jpg", frame.pixels)[1].tobytes()
                        head = b"--%s\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % (BOUNDARY, len(jpeg))
                        self.wfile.write(head + jpeg + b"\r\n")
            except (BrokenPipeError, ConnectionResetError):
                return  # the reader went away

        def log_message(self, format: str, *args: object) -> None:
            pass  # one line per request on stderr would be noise

    socketserver.TCPServer.allow_reuse_address = True
    with socketserver.ThreadingTCPServer(("127.0.0.1", port), Stream) as server:
        print(f"SERVING http://127.0.0.1:{port}/stream.mjpg", flush=True)
        server.serve_forever()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--width", type=int, required=True)
    parser.add_argument("--height", type=int, required=True)
    parser.add_argument("--fps", type=float, required=True)
    args = parser.parse_args()
    serve(args.port, args.width, args.height, args.fps)


if __name__ == "__main__":
    main()
