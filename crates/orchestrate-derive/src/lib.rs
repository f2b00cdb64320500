//! `#[derive(Declared)]`: what a stage declares to the engine (the parameters its key covers
//! and the inputs it reads), read off the struct that runs, so that a stage is written once.
//!
//! The code it writes names the engine `::orchestrate_engine`, a dependency of every crate
//! that has stages.
//!
//! Every named field is a parameter under its own name unless an attribute says otherwise:
//!
//! - `#[key(skip)]`: neither parameter nor input (an estimate's hint, a remedy's wording);
//! - `#[key(input)]`: an input and not a parameter; its type implements `engine::Inputs`
//!   (`Upstream<T>`, options and lists of them, or a type of the stage layer);
//! - `#[key(param)]` beside `input`: a parameter as well (as `with` makes it);
//! - `#[key(nested)]`: a struct that derives `Declared` itself: its parameters under the
//!   field's name, its inputs the stage's;
//! - `#[key(with = f)]`: the parameter is `f(&field)`, its key form;
//! - `#[key(rename = "name")]`: the parameter's name;
//! - `#[key(flatten)]`: the parameter (an object) spread into the stage's, as serde's `flatten`;
//! - `#[key(absent_if = f)]`: left out of the key when `f(&field)`, so that the keys from before
//!   the field existed stay: a key's stability across versions, said where the field is.
//!
//! An input that two fields name alike (the same role and source: the part's mesh, read by
//! both halves of a check) is one input. A struct with no parameter is keyed by `null`.

use proc_macro::TokenStream;
use proc_macro2::TokenStream as Tokens;
use quote::quote;
use syn::{Data, DeriveInput, Fields, Ident, LitStr, Path, parse_macro_input};

#[proc_macro_derive(Declared, attributes(key))]
pub fn derive_declared(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    expand(&input)
        .unwrap_or_else(syn::Error::into_compile_error)
        .into()
}

#[derive(Default)]
struct FieldKey {
    skip: bool,
    input: bool,
    param: bool,
    nested: bool,
    flatten: bool,
    with: Option<Path>,
    rename: Option<LitStr>,
    absent_if: Option<Path>,
}

impl FieldKey {
    fn of(field: &syn::Field) -> syn::Result<FieldKey> {
        let mut key = FieldKey::default();
        for attr in field.attrs.iter().filter(|a| a.path().is_ident("key")) {
            attr.parse_nested_meta(|meta| {
                let flag = |name: &str| meta.path.is_ident(name);
                if flag("skip") {
                    key.skip = true;
                } else if flag("input") {
                    key.input = true;
                } else if flag("param") {
                    key.param = true;
                } else if flag("nested") {
                    key.nested = true;
                } else if flag("flatten") {
                    key.flatten = true;
                } else if flag("with") {
                    key.with = Some(meta.value()?.parse()?);
                } else if flag("rename") {
                    key.rename = Some(meta.value()?.parse()?);
                } else if flag("absent_if") {
                    key.absent_if = Some(meta.value()?.parse()?);
                } else {
                    return Err(meta.error(
                        "expected one of skip, input, param, nested, flatten, with, rename, absent_if",
                    ));
                }
                Ok(())
            })?;
        }
        if key.skip && (key.input || key.param || key.nested || key.with.is_some()) {
            return Err(syn::Error::new_spanned(
                field,
                "`skip` leaves a field out of the key and the inputs: nothing else goes with it",
            ));
        }
        if (key.param || key.nested) && key.with.is_some() {
            return Err(syn::Error::new_spanned(
                field,
                "`with` gives the parameter's key form: `param` or `nested` beside it says nothing",
            ));
        }
        if key.flatten && key.rename.is_some() {
            return Err(syn::Error::new_spanned(
                field,
                "a flattened parameter has no name of its own to rename",
            ));
        }
        if key.param && !key.input {
            return Err(syn::Error::new_spanned(
                field,
                "`param` marks an input that is a parameter as well; without `input` every \
                 field is a parameter already",
            ));
        }
        if key.nested && (key.input || key.with.is_some()) {
            return Err(syn::Error::new_spanned(
                field,
                "`nested` takes the parameters and inputs of the field's own `Declared`",
            ));
        }
        Ok(key)
    }

    fn is_param(&self) -> bool {
        !self.skip && (!self.input || self.param || self.with.is_some())
    }
}

fn expand(input: &DeriveInput) -> syn::Result<Tokens> {
    let name = &input.ident;
    let Data::Struct(data) = &input.data else {
        return Err(syn::Error::new_spanned(
            input,
            "`Declared` is derived for a stage's struct",
        ));
    };
    let Fields::Named(fields) = &data.fields else {
        return Err(syn::Error::new_spanned(
            input,
            "`Declared` needs named fields: each is a parameter under its name",
        ));
    };
    if let Some(attr) = input.attrs.iter().find(|a| a.path().is_ident("key")) {
        return Err(syn::Error::new_spanned(
            attr,
            "`#[key(...)]` says what one field is: put it on the field",
        ));
    }
    let mut params = Vec::new();
    let mut inputs = Vec::new();
    for field in &fields.named {
        let key = FieldKey::of(field)?;
        let ident: &Ident = field.ident.as_ref().expect("named field");
        if key.is_param() {
            let name = key
                .rename
                .clone()
                .unwrap_or_else(|| LitStr::new(&ident.to_string(), ident.span()));
            let value = match (&key.with, key.nested) {
                (Some(with), _) => quote!(&#with(&self.#ident)),
                (None, true) => quote!(&::orchestrate_engine::Declared::params(&self.#ident)),
                (None, false) => quote!(&self.#ident),
            };
            let insert = if key.flatten {
                quote!(params.flatten(#value);)
            } else {
                quote!(params.insert(#name, #value);)
            };
            params.push(match &key.absent_if {
                Some(absent) => quote!(if !#absent(&self.#ident) { #insert }),
                None => insert,
            });
        }
        if key.input {
            inputs.push(
                quote!(::orchestrate_engine::Inputs::push_inputs(&self.#ident, &mut inputs);),
            );
        } else if key.nested {
            inputs
                .push(quote!(inputs.extend(::orchestrate_engine::Declared::inputs(&self.#ident));));
        }
    }
    let (impl_generics, ty_generics, where_clause) = input.generics.split_for_impl();
    let params_body = if params.is_empty() {
        quote!(::orchestrate_engine::declared::Json::Null)
    } else {
        quote! {
            let mut params = ::orchestrate_engine::declared::Params::default();
            #(#params)*
            params.into_json()
        }
    };
    Ok(quote! {
        impl #impl_generics ::orchestrate_engine::Declared for #name #ty_generics #where_clause {
            fn params(&self) -> ::orchestrate_engine::declared::Json {
                #params_body
            }
            #[allow(unused_mut)]
            fn inputs(&self) -> ::std::vec::Vec<::orchestrate_engine::Input> {
                let mut inputs = ::std::vec::Vec::new();
                #(#inputs)*
                ::orchestrate_engine::declared::distinct(inputs)
            }
        }
    })
}
