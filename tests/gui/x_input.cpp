#include "x_input.hpp"

#include <X11/Xlib.h>
#include <X11/extensions/XTest.h>

#include <stdexcept>
#include <string>

namespace tele::test {

namespace {
Display* dpy(void* d) {
  return static_cast<Display*>(d);
}
}  // namespace

XInput::XInput() : display_(XOpenDisplay(nullptr)) {
  if (!display_) throw std::runtime_error("no X display for synthetic input (DISPLAY unset?)");
  int event = 0;
  int error = 0;
  int major = 0;
  int minor = 0;
  if (!XTestQueryExtension(dpy(display_), &event, &error, &major, &minor)) {
    XCloseDisplay(dpy(display_));
    throw std::runtime_error("the X server has no XTest extension");
  }
}

XInput::~XInput() {
  XCloseDisplay(dpy(display_));
}

void XInput::moveTo(int x, int y) {
  XTestFakeMotionEvent(dpy(display_), -1, x, y, CurrentTime);
  XSync(dpy(display_), False);  // the server has taken the event
}

void XInput::leftButton(bool down) {
  XTestFakeButtonEvent(dpy(display_), 1, down ? True : False, CurrentTime);
  XSync(dpy(display_), False);  // the server has taken the event
}

void XInput::key(const char* keysym_name, bool down) {
  const KeyCode code = XKeysymToKeycode(dpy(display_), XStringToKeysym(keysym_name));
  if (code == 0) throw std::runtime_error(std::string("no key for keysym ") + keysym_name);
  XTestFakeKeyEvent(dpy(display_), code, down ? True : False, CurrentTime);
  XSync(dpy(display_), False);  // the server has taken the event
}

}  // namespace tele::test
