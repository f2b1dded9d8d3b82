// Stand-in for JSS's uWebSockets UI (not packaged on Debian): display is a no-op.
#ifndef SIMULATOR_UI_H
#define SIMULATOR_UI_H

#include <memory>
#include <string>

class Register;

class UI {
   public:
    static UI& get_instance() {
        static UI instance;
        return instance;
    }
    void send_string(const std::string&) const {}
    void display_reg(const std::shared_ptr<Register>&) {}
};

#endif  // SIMULATOR_UI_H
