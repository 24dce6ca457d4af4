// Synthetic pointer input through the X server (the XTest extension), as a person's mouse would
// send it: for GUI tests under Xvfb. Xlib's headers stay in x_input.cpp (their macros clash with
// Eigen's and doctest's names).
#pragma once

namespace tele::test {

class XInput {
 public:
  // Connects to $DISPLAY; throws std::runtime_error without one or without XTest.
  XInput();
  ~XInput();
  XInput(const XInput&) = delete;
  XInput& operator=(const XInput&) = delete;

  // Moves the pointer to screen coordinates (x, y).
  void moveTo(int x, int y);
  // Presses or releases the left button.
  void leftButton(bool down);
  // Presses or releases the key of an X keysym name ("e", "Shift_L").
  void key(const char* keysym_name, bool down);

 private:
  void* display_ = nullptr;  // Display*
};

}  // namespace tele::test
