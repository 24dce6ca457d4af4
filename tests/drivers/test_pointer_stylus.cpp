#include <doctest/doctest.h>

#include <atomic>
#include <thread>

#include "tele/drivers/pointer_stylus.hpp"

using namespace tele;

TEST_CASE("the pointer stylus moves within its workspace and reports buttons and force") {
  PointerStylus s(PointerStylusParams{0.1, 2.5});
  CHECK(s.maxForceN() == 2.5);
  CHECK(s.read(0).X_device_stylus.p == Vec3::Zero());

  s.moveBy(Vec3(0.02, -0.01, 0.005));
  s.setButtons(kButtonClutch | kButtonGripper);
  HapticSample h = s.read(1);
  CHECK(h.X_device_stylus.p.isApprox(Vec3(0.02, -0.01, 0.005)));
  CHECK(h.buttons == (kButtonClutch | kButtonGripper));
  CHECK(h.X_device_stylus.q.isApprox(Quat::Identity()));

  // The linkage stops it at the workspace's faces, and bad input moves nothing.
  s.moveBy(Vec3(1.0, -1.0, 0.0));
  CHECK(s.read(2).X_device_stylus.p.isApprox(Vec3(0.1, -0.1, 0.005)));
  s.moveBy(Vec3(std::nan(""), 0.0, 0.0));
  CHECK(s.read(3).X_device_stylus.p.isApprox(Vec3(0.1, -0.1, 0.005)));
  CHECK(s.state().X_device_stylus.p.isApprox(Vec3(0.1, -0.1, 0.005)));

  s.writeForce(Vec3(0.5, 0.0, -1.0), 4);  // a mouse cannot render it: nothing changes
  CHECK(s.read(5).X_device_stylus.p.isApprox(Vec3(0.1, -0.1, 0.005)));
}

TEST_CASE("the haptic loop reads whole states while the window thread moves the stylus") {
  PointerStylus s;
  std::atomic<bool> done{false};
  std::thread ui([&] {
    // Moves along the diagonal: every consistent state has x == y == z.
    for (int i = 0; i < 20000; ++i) s.moveBy(Vec3::Constant(i % 2 ? 1e-5 : -0.5e-5));
    done.store(true);
  });
  int torn = 0;
  int reads = 0;
  bool finished = false;
  do {
    finished = done.load();
    const Vec3 p = s.read(0).X_device_stylus.p;
    if (p.x() != p.y() || p.y() != p.z()) ++torn;
    ++reads;
  } while (!finished);
  ui.join();
  CHECK(reads > 0);
  CHECK(torn == 0);
  CHECK(s.read(0).X_device_stylus.p.isApprox(Vec3::Constant(10000 * 0.5e-5)));
}
