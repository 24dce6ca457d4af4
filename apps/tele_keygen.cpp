// tele-keygen: makes the long-term identities of a master and a slave for security.key_dir.
//
//   tele-keygen keys/           # keys/master.key, master.pub, slave.key, slave.pub
//
// On two machines, the master keeps master.key and slave.pub, the slave slave.key and
// master.pub; secret keys are mode 0600 and are refused when group or others can read them.
#include <filesystem>
#include <iostream>

#include "tele/config/cli.hpp"
#include "tele/core/error.hpp"
#include "tele/net/secure_session.hpp"

int main(int argc, char** argv) {
  CLI::App app{"tele-keygen: makes master and slave identity keys for security.key_dir",
               "tele-keygen"};
  std::string dir;
  bool force = false;
  app.add_option("dir", dir, "Directory for master.key, master.pub, slave.key, slave.pub")
      ->required();
  app.add_flag("--force", force, "Replace keys already in the directory");
  return tele::runMain(argc, argv, app, [&] {
    for (const char* f : {"master.key", "slave.key"}) {
      if (!force && std::filesystem::exists(std::filesystem::path(dir) / f)) {
        throw tele::ConfigError(dir + "/" + f + " exists: pass --force to replace the keys");
      }
    }
    tele::net::writeKeyDir(dir);
    std::cout << "tele-keygen: wrote " << dir << "/{master,slave}.{key,pub}; the master needs "
              << "master.key and slave.pub, the slave slave.key and master.pub" << std::endl;
    return 0;
  });
}
