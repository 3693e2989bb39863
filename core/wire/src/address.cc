#include "mugshot/wire/address.h"

#include <string>

namespace mugshot::wire {

Status ValidateAddress(std::string_view address) {
  if (address.empty()) return InvalidArgumentError("address is empty");
  if (address.rfind("unix:", 0) == 0 || address.rfind("unix-abstract:", 0) == 0) {
    return OkStatus();
  }
  const std::size_t bracket = address.rfind(']');
  const std::size_t colon = address.rfind(':');
  if (colon == std::string_view::npos ||
      (bracket != std::string_view::npos && colon < bracket)) {
    return OkStatus();  // no port: the scheme's default
  }
  const std::string_view port = address.substr(colon + 1);
  // "dns:///host" has its last ':' in the scheme.
  if (port.rfind("//", 0) == 0) return OkStatus();
  if (port.empty() || port.size() > 5 ||
      port.find_first_not_of("0123456789") != std::string_view::npos ||
      std::stoul(std::string(port)) > 65535) {
    return InvalidArgumentError("address \"" + std::string(address.substr(0, 200)) +
                                "\": port must be a number in 0..65535");
  }
  return OkStatus();
}

}  // namespace mugshot::wire
